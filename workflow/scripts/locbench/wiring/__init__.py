"""How the configuration, the file layout and the stages are wired together."""
