"""A fleet of dumps run in parallel (``stage.batch``), on local processes or a Dask cluster."""
