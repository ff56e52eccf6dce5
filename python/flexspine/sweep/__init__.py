"""Design-space sweeps of the take-off and flight (``flexspine sweep``), on Dask.
"""
