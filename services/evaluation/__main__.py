"""``python -m services.evaluation``: run the evaluation service."""

from services.evaluation.service import Settings, main

if __name__ == "__main__":
    main(Settings.from_cli())
