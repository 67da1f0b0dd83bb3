"""``ehss report``: one self-contained HTML page per config or run folder (content.py: the
sections; from_config.py / from_run_dir.py: where their data comes from; page.py: the HTML)."""
