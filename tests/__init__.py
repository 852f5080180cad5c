"""The uasnet test suite."""
