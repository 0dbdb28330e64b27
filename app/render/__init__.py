"""Other representations of a prediction document: CSV (``csv_format``) and plots (``plots``)."""
