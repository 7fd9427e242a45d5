# Status word of the inertial unit over a span of samples during which it did not change.
# One message per span; the stamp is the end of the first sample interval of the span
# (unit time, plus the session's start_utc where known).
#
# status bits (docs/formats.md §1): 0-2 gyro X/Y/Z valid, 3-5 accelerometer X/Y/Z valid,
# 8 built-in test failed; the other bits are 0. Axes are the body frame of the case:
# X right, Y forward (longitudinal), Z up.

builtin_interfaces/Time stamp

# The unit's status word, constant over the span.
uint16 status

# Unit sequence counters (u32, wrapping at 2^32) of the first and last sample of the span.
uint32 sequence_first
uint32 sequence_last

# Number of samples in the span actually present in the archive (gaps excluded).
uint32 sample_count
