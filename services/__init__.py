"""mimic's services, one sub-package per service (folder name = service name with '_' for '-')."""
