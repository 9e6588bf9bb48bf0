"""Reports of calibrations: text now; HTML and PDF build on it."""
