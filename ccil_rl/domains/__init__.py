"""Task domains: each module builds the TaskSpecs of one family of tasks."""
