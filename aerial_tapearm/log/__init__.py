"""Recording a run: MCAP time series (opens in Foxglove) and PNG plots."""
