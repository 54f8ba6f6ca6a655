"""Recording: MCAP time series (opens in Foxglove)."""
