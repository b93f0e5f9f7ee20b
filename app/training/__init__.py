"""The Training workspace: train a model from the open project and look inside it (the paper's Figs 3, 4, 11)."""
