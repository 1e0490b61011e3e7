// Build: `npm ci && npm run build` writes viewer/dist/ (index.html + hashed assets), which
// `shardmesh view` serves as it is. Relative asset paths, so the page works under any prefix.
import { defineConfig } from 'vite';

export default defineConfig({
  base: './',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    chunkSizeWarningLimit: 2000,
    // three.js is bundled into the page: nothing is fetched from elsewhere at run time.
    assetsInlineLimit: 0,
  },
});
