"""Reports: what a person reads: tables, plots and mask images of the results."""
