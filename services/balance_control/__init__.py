"""Balance control: the whole-body velocity QP, support-mode transitions and ZMP walking for the NAO (seeds 1-2)."""
