"""Review from the MCAP file alone: metrics, reports, comparisons and run figures."""
