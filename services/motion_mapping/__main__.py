"""``python -m services.motion_mapping``: run the motion-mapping service."""

from services.motion_mapping.service import Settings, main

if __name__ == "__main__":
    main(Settings.from_cli())
