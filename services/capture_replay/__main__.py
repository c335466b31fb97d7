"""``python -m services.capture_replay``: run the capture-replay service."""

from services.capture_replay.service import Settings, main

if __name__ == "__main__":
    main(Settings.from_cli())
