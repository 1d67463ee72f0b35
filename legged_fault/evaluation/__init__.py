"""Measuring a trained policy as the paper does: metrics, the Table III and Fig. 6 protocols,
learning curves, and rerun recordings."""
