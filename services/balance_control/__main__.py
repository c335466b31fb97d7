"""``python -m services.balance_control``: run the balance-control service."""

from services.balance_control.service import Settings, main

if __name__ == "__main__":
    main(Settings.from_cli())
