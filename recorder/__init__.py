"""MCAP recording and reading."""
