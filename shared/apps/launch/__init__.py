"""Running the service graph as local processes from compose.yaml's service definitions."""
