"""``python -m services.policy_inference``: run the policy-inference service."""

from services.policy_inference.service import Settings, main

if __name__ == "__main__":
    main(Settings.from_cli())
