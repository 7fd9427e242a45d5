"""The science core on numpy arrays: Earth model, rotations, alignment, strapdown, estimators.

Nothing here knows of MCAP, Rerun or the CLI. Conventions (frames ENU / RFU, C = C_b^n, error
signs, SI units inside) are those of the package docstring, :mod:`pipeline`, and docs/method.md.
"""
