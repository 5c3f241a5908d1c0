# the authors' release format (data.path=FILE.pkl): read with a restricted unpickler that runs no code
source: release_pickle
