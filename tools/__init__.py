"""Development tools of the project (not part of the workflow or its library)."""
