"""What runs leave behind: safe output folders and files, figures, Rerun recordings."""
