"""MCAP archives of the pipeline: ros2msg schemas and topics, bulk CDR codec, writer, reader.

- :mod:`pipeline.archive.schemas`: schema texts (``schema_text``), ``TOPICS`` (channel table).
- :mod:`pipeline.archive.codec`: ``encode_imu``, ``encode_temperature``, ``encode_vector3_stamped``,
  ``encode_quaternion_stamped``, ``encode_gyro_bias_estimate``, ``encode_imu_status``,
  ``encode_log``; ``decode`` / ``decode_one`` / ``decode_many``.
- :mod:`pipeline.archive.writer`: ``ArchiveWriter`` (atomic, lz4 chunks, ``copy_from``).
- :mod:`pipeline.archive.reader`: ``ArchiveReader`` (``topics``, ``metadata``, ``attachments``,
  ``read_topic``, ``read_imu``) and ``read_imu_record`` -> (ImuRecord, Session).
- :mod:`pipeline.archive.timebase`: log time <-> unit time with the session's ``start_utc``.
- :mod:`pipeline.archive.inspect`: what ``pipeline inspect`` prints.
"""

from pipeline.archive.reader import ArchiveReader, read_imu_record
from pipeline.archive.writer import ArchiveWriter

__all__ = ["ArchiveReader", "ArchiveWriter", "read_imu_record"]
