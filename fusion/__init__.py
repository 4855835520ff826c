"""The navigation filter (Park & Gao 2008 and beyond)."""
