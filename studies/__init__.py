"""frde studies: a base case plus axes to sweep; expansion, hashes, tables and plots."""
