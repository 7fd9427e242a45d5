"""The simulator of a unit standing still: configuration and presets, noise processes, faults
and the encoding of each dump form."""
