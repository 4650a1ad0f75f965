"""Prediction files, one module per format, each reading and writing its own: `npz` (mpbench's),
`mpbench_parquet` (mpbench's parquet), `av2_challenge` (av2-api's challenge parquet), `av1_h5`
(argoverse-api's h5); `common` what they share, `registry` the list of formats with
`read_predictions` (`mpbench score`) and `write_submission` (`mpbench predict`)."""
