"""Learning: the hex networks, the algorithms, trained models as policies and their file
format, and the training run (config, checkpoints, SB3 glue). Imports torch and SB3."""
