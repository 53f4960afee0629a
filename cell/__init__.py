"""tracecell cell: the daemon, its Zenoh interface, job queue, status and the CLI."""
