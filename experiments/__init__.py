"""The `gtamp` command line: experiment configs in, results files, plots and tables out."""
