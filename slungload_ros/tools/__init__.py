"""The `slungload` command and its subcommands (no ROS needed unless a subcommand says so)."""
