"""Looking at a run: screenshots of saved Meshcat pages with headless Chromium."""
