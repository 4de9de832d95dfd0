"""The apps on top of the library and train/: the command line and reproduce."""
