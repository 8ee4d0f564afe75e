"""Offline datasets: collection, the HDF5 schema, dataset cards and samplers for learners."""

from covert_hunt.data.schema import Dataset, DatasetError, read_dataset, write_dataset

__all__ = ["Dataset", "DatasetError", "read_dataset", "write_dataset"]
