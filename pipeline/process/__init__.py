"""The process stage: raw archive -> processed archive and passport (``stage.process``)."""
