"""The worker runner: claims queued jobs and runs them (local processes, or Ray tasks)."""
