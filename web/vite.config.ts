import { defineConfig } from "vite";

// The studio server embeds dist/ into the binary; keep file names stable and few.
export default defineConfig({
  base: "/",
  build: {
    outDir: "dist",
    emptyOutDir: true,
    assetsInlineLimit: 0,
    chunkSizeWarningLimit: 2000,
    rollupOptions: {
      output: {
        entryFileNames: "assets/[name].js",
        chunkFileNames: "assets/[name].js",
        assetFileNames: "assets/[name][extname]",
      },
    },
  },
  server: {
    proxy: { "/ws": { target: "ws://127.0.0.1:7878", ws: true }, "/api": "http://127.0.0.1:7878" },
  },
});
