"""The results page: every figure of the documentation, regenerated from the command that measures it."""
