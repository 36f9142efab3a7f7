"""The edge's input and output: config schemas and YAML line marks, text files, CSV
experiment data (units converted here, once), HDF5 results and YAML fit files, atomic output
files and folders, provenance. Nothing here computes physics."""
