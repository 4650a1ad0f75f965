"""mpbench: accuracy and cost of vehicle motion predictors, measured side by side."""

__version__ = "0.1.0"
