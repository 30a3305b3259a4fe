"""The risley graphs: what the launch files share (`graph`)."""
