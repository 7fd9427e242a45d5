"""Archive write and /imu/data read times for one record (425,000 samples), beside baselines.

    .venv/bin/python benchmarks/read_imu.py [--n 425000] [--baseline-n 42500] [--full-baseline]

Ours: codec.encode_imu + ArchiveWriter.write_messages (numpy chunk records, zstd), and
ArchiveReader.read_imu (chunk index -> decompress -> fixed-size record slicing).
Baselines, in the same process on the same payloads: the mcap library's Writer.add_message per
message (payloads already encoded), and mcap iter_decoded_messages + mcap-ros2-support decoding.
The read baseline costs ~20-80 us a message, so by default it runs on the first --baseline-n
messages and is scaled per message to N (printed as such); --full-baseline runs it on all.
Targets (docs/design.md §6): read <= 0.5 s; ingest <= 3 s in total, of which this write is a part.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType  # noqa: E402
from mcap.writer import Writer as McapWriter  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from benchmarks._baselines import best_of as shared_best_of  # noqa: E402
from pipeline.archive import codec  # noqa: E402
from pipeline.archive import schemas as sch  # noqa: E402
from pipeline.archive.reader import ArchiveReader, read_imu_record  # noqa: E402
from pipeline.archive.writer import ArchiveWriter  # noqa: E402
from pipeline.core.vocabulary import IMU_DATA_TOPIC  # noqa: E402


def best_of(repeat: int, fn):  # noqa: ANN001, ANN201
    """(best wall time [s], the best run's return value)."""
    best, _times, out = shared_best_of(repeat, fn)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=425_000)
    ap.add_argument("--baseline-n", type=int, default=42_500)
    ap.add_argument("--full-baseline", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n = args.n
    nb = n if args.full_baseline else min(n, args.baseline_n)

    rng = np.random.default_rng(0)
    t_ns = np.arange(1, n + 1, dtype=np.int64) * 10_000_000
    seq = np.arange(n, dtype=np.int64) + 2**32 - n // 2  # wraps half way
    gyro = rng.normal(0, 1e-4, (n, 3)).astype(np.float32).astype(np.float64)
    accel = (rng.normal(0, 1e-3, (n, 3)) + [0, 0, 9.8155]).astype(np.float32).astype(np.float64)

    with tempfile.TemporaryDirectory() as tmp:
        ours = Path(tmp) / "ours.mcap"
        base = Path(tmp) / "baseline.mcap"

        t_enc, payloads = best_of(args.repeat, lambda: codec.encode_imu(t_ns, gyro, accel))

        def write_ours() -> None:
            with ArchiveWriter(ours, overwrite=True) as w:
                w.write_messages(IMU_DATA_TOPIC, sch.IMU, t_ns, payloads, sequence=seq)

        t_write, _ = best_of(args.repeat, write_ours)

        rows = [bytes(r) for r in payloads]  # the baseline gets its payloads ready-made too

        def write_baseline() -> None:
            with open(base, "wb") as fh:
                w = McapWriter(fh, compression=CompressionType.ZSTD)
                w.start(profile="ros2", library="baseline")
                sid = w.register_schema(sch.IMU, "ros2msg", sch.schema_text(sch.IMU).encode())
                cid = w.register_channel(IMU_DATA_TOPIC, "cdr", sid)
                for i in range(n):
                    w.add_message(cid, int(t_ns[i]), rows[i], int(t_ns[i]), int(seq[i] % 2**32))
                w.finish()

        t_write_base, _ = best_of(1, write_baseline)

        t_read, imu = best_of(args.repeat, lambda: ArchiveReader(ours).read_imu())
        t_record, _ = best_of(args.repeat, lambda: read_imu_record(ours))
        assert np.array_equal(imu["angular_velocity_radps"], gyro)

        def read_baseline() -> np.ndarray:
            out = np.empty((nb, 6))
            with open(ours, "rb") as fh:
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                for i, (_s, _c, _m, d) in enumerate(
                    reader.iter_decoded_messages(topics=[IMU_DATA_TOPIC])
                ):
                    if i == nb:
                        break
                    w, a = d.angular_velocity, d.linear_acceleration
                    out[i] = (w.x, w.y, w.z, a.x, a.y, a.z)
            return out

        t_read_base_nb, ref = best_of(1, read_baseline)
        assert np.array_equal(ref[:, :3], gyro[:nb])
        t_read_base = t_read_base_nb * n / nb

        size_ours, size_base = os.path.getsize(ours), os.path.getsize(base)

    print(f"{IMU_DATA_TOPIC}, {n} messages of {payloads.shape[1]} bytes (best of {args.repeat})")
    print(f"  encode (codec.encode_imu)             {t_enc:7.3f} s")
    mb_ours, mb_base = size_ours / 1e6, size_base / 1e6
    print(f"  write  ArchiveWriter                  {t_write:7.3f} s   file {mb_ours:.1f} MB")
    print(f"  write  mcap Writer.add_message        {t_write_base:7.3f} s   file {mb_base:.1f} MB")
    print(f"         ratio baseline / ours           {t_write_base / t_write:7.1f} x")
    print(f"  read   ArchiveReader.read_imu         {t_read:7.3f} s   (target <= 0.5 s)")
    print(f"  read   read_imu_record (ImuRecord)    {t_record:7.3f} s")
    how = "all" if nb == n else f"{nb} messages, scaled x{n / nb:.1f}"
    print(f"  read   mcap iter_decoded + ros2 decode {t_read_base:7.3f} s   ({how})")
    print(f"         ratio baseline / ours           {t_read_base / t_read:7.1f} x")


if __name__ == "__main__":
    main()
