"""The lab: what the project runs to measure itself (campaigns, the scorecard, calibration, benches, the golden
runs), apart from what a user runs.  It flies through ``dotpaint run`` like any client; its own dependencies are
the ``lab`` extra (``pip install -e '.[lab]'``)."""
