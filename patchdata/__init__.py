"""patchdata package."""
