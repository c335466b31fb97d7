"""``python -m services.trajectory_planning``: run the trajectory-planning service."""

from services.trajectory_planning.service import Settings, main

if __name__ == "__main__":
    main(Settings.from_cli())
