"""The asyncio runtime and the pipeline it shares with replay."""
