"""The reference's three case studies (dissertation chapter 6; CASE_STUDIES.md): one script and one parameter
file each. `python -m cases {rossing,argyle,california} cases/<case>.toml [--out DIR]`."""
