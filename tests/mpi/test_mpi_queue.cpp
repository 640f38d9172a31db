// Run under mpirun (tests/CMakeLists.txt): the dynamic work queue hands every index of the
// order out exactly once over all ranks and threads, in the order given (rank 0 serves them
// first to last), and rank 0's progress counts every completion and failure once.
// Exit 0 when every check holds; 1 with the failed checks on stderr.
#include <mpi.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <thread>
#include <vector>

#include "wiresim/mpi.hpp"

int main(int argc, char** argv) {
  int failures = 0;
  auto expect = [&](bool ok, const char* what) {
    if (!ok) {
      std::fprintf(stderr, "FAILED: %s\n", what);
      ++failures;
    }
  };
  {
    wiresim::mpi::Session session(argc, argv);
    const int n = 240;
    std::vector<int> order(n);
    for (int i = 0; i < n; ++i) order[i] = (i * 97) % n;  // a permutation (97 is prime to 240)
    int last_completed = 0, last_failed = 0;
    std::vector<int> mine;
    std::mutex mine_mutex;
    {
      wiresim::mpi::WorkQueue queue(session, order, [&](int c, int f) {
        last_completed = c;
        last_failed = f;
      });
#pragma omp parallel num_threads(2)
      {
        int i = queue.next();
        while (i >= 0) {
          {
            std::lock_guard lock(mine_mutex);
            mine.push_back(i);
          }
          // Uneven work: some runs 20 times longer than others.
          std::this_thread::sleep_for(std::chrono::microseconds(i % 20 == 0 ? 4000 : 200));
          i = queue.next(i, i % 3 == 0);
        }
      }
      queue.close();
    }
    // Every index exactly once over the ranks.
    int count = static_cast<int>(mine.size());
    std::vector<int> counts(session.size());
    MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
    std::vector<int> displs(session.size(), 0), all(n);
    for (int r = 1; r < session.size(); ++r) displs[r] = displs[r - 1] + counts[r - 1];
    MPI_Gatherv(mine.data(), count, MPI_INT, all.data(), counts.data(), displs.data(), MPI_INT, 0,
                MPI_COMM_WORLD);
    if (session.rank() == 0) {
      int total = 0;
      for (int c : counts) total += c;
      expect(total == n, "every index handed out once (count)");
      std::sort(all.begin(), all.end());
      bool each_once = total == n;
      for (int i = 0; each_once && i < n; ++i) each_once = all[i] == i;
      expect(each_once, "every index handed out once (values)");
      expect(last_completed == n, "rank 0's progress counts every completion");
      expect(last_failed == n / 3, "rank 0's progress counts every failure (i % 3 == 0)");
      if (session.size() > 1) {
        bool everyone_worked = true;
        for (int c : counts) everyone_worked = everyone_worked && c > 0;
        expect(everyone_worked, "every rank got work");
      }
      std::printf("%d ranks: %d indices; per rank:", session.size(), total);
      for (int c : counts) std::printf(" %d", c);
      std::printf("\n");
    }
    MPI_Bcast(&failures, 1, MPI_INT, 0, MPI_COMM_WORLD);
  }
  return failures == 0 ? 0 : 1;
}
