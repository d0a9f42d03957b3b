"""OpenUSD backend (.usda, .usdc, .usdz)."""
