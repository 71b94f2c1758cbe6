"""The command lines of train.py and evaluate.py, and their checks of output paths."""
