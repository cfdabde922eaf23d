-- The queue's counters. ARGV: prefix.
-- Returns {queued, submitted, superseded, cancelled, requeued, in flight, dead-lettered}.
local P = ARGV[1]
local queued = 0
for _, s in ipairs(redis.call('SMEMBERS', P .. 'ringset')) do
  queued = queued + redis.call('ZCARD', P .. 'q:' .. s)
end
local c = redis.call('HMGET', P .. 'stats', 'submitted', 'superseded', 'cancelled', 'requeued', 'dead')
return {queued, tonumber(c[1]) or 0, tonumber(c[2]) or 0, tonumber(c[3]) or 0, tonumber(c[4]) or 0, redis.call('ZCARD', P .. 'inflight'), tonumber(c[5]) or 0}
